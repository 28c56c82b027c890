"""The paper's dataset study (Sec. IV) as a ROS-free library; ``mapval study`` is its command line.

Per frame (:mod:`.frame`, independent of every other frame, so it runs on a
process pool or a Dask cluster: :mod:`.executors`): data cleaning
(:mod:`.cleaning`), the localization correction on the ground truth, the ground
truth and the prediction validated at the corrected pose, and the BEV error
cells of both (:mod:`.pixels`). Over all frames: the frames kept for the
thresholds, the box statistics and the two named threshold sets
(:mod:`.thresholds`), the frames reported and their error type
(:mod:`.classify`), pixel precision and recall against the threshold, and the
outputs (:mod:`.plots`, :mod:`.examples`, :mod:`.report`). Per-frame results
are stored as they finish (:mod:`.store`), so a stopped study resumes.
"""
