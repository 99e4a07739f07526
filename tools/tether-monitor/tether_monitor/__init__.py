"""tether-monitor: a live per-axis view of a Tether rig bus, decoded with the DBC that
`tether gen dbc` generates (docs/dbc/<rig>.dbc), from SocketCAN or a candump log."""

__version__ = "0.1.0"
