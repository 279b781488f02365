"""stereo package."""
