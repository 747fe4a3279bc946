"""Pictures: one view with its grasps and bins, and the dataset plots."""
