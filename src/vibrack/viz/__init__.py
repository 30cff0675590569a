"""Pictures: racks and keypoints drawn on frames, contact sheets of data sets."""
