"""Finger designs and the study around them (above theory/, which it applies): the study
file and its loader (:mod:`.study`: designs, grasps, fitness), the computational study of
the paper's Sec. 2.3 (:mod:`.design_study`) and its plots (:mod:`.plots`)."""
