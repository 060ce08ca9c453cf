"""Finger designs and the study around them (above theory/, which it applies): the study
file and its loader (:mod:`.study`: designs, grasps, fitness), a rig's measured losses
(:mod:`.rig_losses`), the design optimization of the paper's Sec. 2.3, its computational
study (:mod:`.optimization`), and its figures (:mod:`.optimization_plots`)."""
