"""rosbag2 MCAP bags, as the experiment writes them and the analysis reads them: the writer
(:mod:`.recorder`), the reader (:mod:`.reader`), repair of interrupted or damaged bags
(:mod:`.bag_repair`), CDR (:mod:`.cdr`), message definitions, QoS and metadata
(:mod:`.msg_definitions`, :mod:`.qos`, :mod:`.metadata`) and the run's own records
(:mod:`.run_info`: plan, prediction, rules, phase markers)."""
