"""The searches' choices on the command line: which search, and how far from the GPS fix it looks.

Apart from the searches (shapely, OpenCV) so that the parser of ``mapval validate``,
``localize`` and ``study`` reads them alone.
"""

#: The searches ``--method`` chooses from.
METHODS = ("dense", "grid")
#: How far from the GPS fix a search looks by default, metres (``--search-radius``).
DEFAULT_RADIUS_M = 15.0
