"""Where the package's configuration files live (the package-wide lookup)."""

from tendon_grasp_ros.common.paths import config_dir, config_file

__all__ = ["config_dir", "config_file"]
