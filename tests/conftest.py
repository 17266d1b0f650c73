"""Every test leases its own ROS domain: a ROS_DOMAIN_ID inherited from the shell would
put all graph runs of the suite (and the user's own nodes) into one domain."""

import os

os.environ.pop("ROS_DOMAIN_ID", None)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
