"""Video and frame batches: inputs, tracking, sequence fitting, resumable runs."""
