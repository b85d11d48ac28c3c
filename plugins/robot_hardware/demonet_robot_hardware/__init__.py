"""Skeleton: this plugin loads but offers no implementation yet (see its issue)."""
