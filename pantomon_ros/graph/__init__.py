"""The rig's graph: its description (shared with the launch file), DDS isolation on one host, the nodes as
processes, and a client that drives and watches a running graph."""
