"""What every layer uses: the strict YAML loader and its error, the package's paths, and
throttled logging. Imports nothing else of the package."""
