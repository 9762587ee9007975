"""The video flags of `smplify fit` and their mapping onto fit_video's arguments."""

from __future__ import annotations

import argparse

from smplify.cli.video_args import _kwargs, add_video_arguments, is_video_input, wants_video


def test_flags_map_onto_fit_video():
    from smplify.cli.fit_command import add_arguments

    p = argparse.ArgumentParser()
    add_arguments(p)
    # fit_command adds the video flags itself; parsing proves they don't clash with the image flags
    args = p.parse_args(["clip.mp4", "--every", "2", "--start", "10", "--end", "50", "--window", "8",
                         "--workers", "3", "--no-overlay", "--fov", "60", "--max-people", "2"])
    kw = _kwargs(args)
    assert (kw["every"], kw["start"], kw["end"], kw["window"]) == (2, 10, 50, 8)
    assert kw["overlay"] is False and kw["fov"] == 60 and kw["detector_options"] == {}
    assert kw["ranking"].max_people == 2  # the best 2 after ranking, not the detector's largest 2
    assert args.workers == 3 and is_video_input("clip.mp4") and not is_video_input("photo.jpg")


def test_folders_are_photos_unless_sequence(tmp_path):
    p = argparse.ArgumentParser()
    p.add_argument("inputs", nargs="+")
    add_video_arguments(p)
    assert not wants_video(p.parse_args([str(tmp_path)]))
    assert wants_video(p.parse_args([str(tmp_path), "--sequence"]))
    assert wants_video(p.parse_args(["a.mp4"])) and wants_video(p.parse_args([str(tmp_path / "*.jpg")]))
    assert not wants_video(p.parse_args(["a.jpg", "b.png"]))
