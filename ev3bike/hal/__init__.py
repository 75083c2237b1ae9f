"""Hardware-abstraction layer: one interface, two backends (ev3 on the brick, fake on the PC)."""
