"""Tests of the environments and the RTA-facing interface they expose."""
