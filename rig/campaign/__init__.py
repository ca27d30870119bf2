"""Campaigns: the thesis's chapter-6 lab day run by the tool (README.md in this folder)."""
