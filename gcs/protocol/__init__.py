"""gcs.protocol: the ground station's MAVLink side: the link, its router process, the mission protocol, the port plan."""
