"""Deployment: hardware drivers (OpenCV camera, CANopen drives), fault injection, a locked-down
Zenoh bus (access control, TLS) and the one-process-per-node launcher."""
