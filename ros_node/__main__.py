"""``python -m ros_node``: the rotor node."""
from .rotor_node import main

raise SystemExit(main())
