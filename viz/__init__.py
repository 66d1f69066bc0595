"""Figures (matplotlib) and, later, Rerun views. The only package that draws."""
