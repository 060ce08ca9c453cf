"""Starting a whole trial: the rig, theory and experiment nodes as processes over DDS, or
the lockstep engine in this process (:mod:`.trial`)."""
