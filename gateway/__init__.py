"""The measurement-cell gateway: state machines, transports, metrology, storage and the CLI."""
