"""The poor-link bench: the hub and a room in one network namespace, an impaired client in
another, a shaped, lossy, stalling and delayed link between (``scripts/netlink``)."""
