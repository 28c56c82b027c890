"""Generated test data of our own: a small OSM town (:mod:`.town`), Cityscapes-like frames ray-cast
(:mod:`.raycast`) through a world built around its roads (:mod:`.world`), errors injected into them
(:mod:`.injection`), and the dataset writer behind ``mapval synth`` (:mod:`.generate`, its options in :mod:`.options`,
the truth it records in :mod:`.truth`)."""
