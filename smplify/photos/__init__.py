"""Photos: single images and folders fitted in batches (see :func:`smplify.photos.batch.fit_photos`)."""
