//! Keypoints (placeholder).
