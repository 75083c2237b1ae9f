"""Test rigs that need no brick: a fake ev3dev sysfs tree and the kernel behind it (PC only)."""
