"""``python -m surround_reid_ros`` is the ``surround-reid`` command."""

from surround_reid_ros.cli import main

main()
