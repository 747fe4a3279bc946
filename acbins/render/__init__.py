"""Off-screen depth rendering: camera poses, backends, back-projection, point sampling."""
