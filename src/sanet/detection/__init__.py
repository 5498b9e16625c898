"""Expert detection, buffered cropping, multi-expert masking and tracking."""
