"""Tools around a cell, for the people working with it: the live view for Foxglove and Lichtblick (:mod:`.view`,
behind :mod:`.wsrelay`), ROS 2 recordings (:mod:`.ros2`, with the ``.msg`` files in ``ros2/``), the plugin
template (:mod:`.scaffold`) and the plugin authors' test kit (:mod:`.testing`, a pytest plugin, also
``demonet.tools.testing``). Imports every layer below the CLI."""
