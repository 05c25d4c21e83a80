"""The operator's console at the rig, ROS-free: what its live page shows (:mod:`.state`), the curves decimated for
the screen (:mod:`.series`) and previewed while a test runs (:mod:`.preview`), a unit's history from the fleet store
(:mod:`.history`), the page's protocol (:mod:`.protocol`) and the server of the page (:mod:`.server`, standard
library only; the page's files in ``static/``, shipped in the package). ``pantomon_ros.console`` is the node that
feeds it from the graph."""
