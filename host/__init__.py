"""Host side: the ``lanner`` command line, frame I/O and (later) the transports."""
