"""Test doubles and the plugin contract kit: what afi-bt's tests and third-party plugin packages test against."""
