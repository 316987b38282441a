//! chaomask-channel: wire format, transports and impairments (work in progress).
