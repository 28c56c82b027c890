"""Generated test data of our own: a small OSM town (:mod:`.town`), ray-cast Cityscapes-like frames
(:mod:`.scene`) and the dataset writer behind ``mapval synth`` (:mod:`.generate`)."""
