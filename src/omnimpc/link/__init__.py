"""The robot link (docs/protocol.md): framing, transports, robot emulator, supervisor.

Modules, one job each:

* :mod:`.codec` - frames and signing over the C implementation (core/src/link.c via cffi);
* :mod:`.keys` - link key files (32 bytes, mode 0600);
* :mod:`.transport` - serial device (pyserial) or pseudo-terminal, select-based;
* :mod:`.session` - the PC's end: numbered frames out, time-stamped messages in;
* :mod:`.odometry` - body twist and pose from cumulative encoder counts;
* :mod:`.faults` - seeded loss, corruption and delay for the emulator;
* :mod:`.emulator` - the simulated plant behind the protocol (``omnimpc robot-sim``);
* :mod:`.supervisor` - the cascade at T_s over the link (``omnimpc run``);
* :mod:`.linktest` - round trips and error counts (``omnimpc link-test``);
* :mod:`.cli` - those three commands.
"""
