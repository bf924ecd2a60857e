"""Contact: the rigid structure (paper section 3.1) and crack lips (section 2.2)."""
