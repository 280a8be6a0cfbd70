"""Shipped world YAMLs (package data)."""
