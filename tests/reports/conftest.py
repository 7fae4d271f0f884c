"""Markers of the report tests."""

from __future__ import annotations


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "browser: opens a page in headless Chromium (skipped where it is absent)")
