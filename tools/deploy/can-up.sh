#!/usr/bin/env bash
# Bring up the exoskeleton's SocketCAN interface (run as root, before the controller).
#
#   tools/deploy/can-up.sh [IFACE]        # default can0
#
# 1 Mbit/s (the bus plan's bitrate: `exo bus-load`), an automatic restart 100 ms after a
# bus-off (the controller and the drives' heartbeat consumers have stopped everything by then;
# without it the interface stays down until someone intervenes), and a transmit queue of
# 1000 frames, a few milliseconds of this bus, so that a cycle's burst of frames is never
# dropped by the kernel. A vcan interface (tests, vcanvm) has no bitrate: it is only set up.
set -euo pipefail
iface="${1:-can0}"
if ! ip link show "$iface" > /dev/null 2>&1; then
    echo "can-up: no interface $iface (is the adapter plugged in and its driver loaded?)" >&2
    exit 2
fi
ip link set "$iface" down
if ip -details link show "$iface" | grep -q "vcan"; then
    ip link set "$iface" txqueuelen 1000
else
    ip link set "$iface" type can bitrate 1000000 restart-ms 100
    ip link set "$iface" txqueuelen 1000
fi
ip link set "$iface" up
ip -details -statistics link show "$iface"
