# One folder per process: services/<name>/{<name>.hpp,<name>.cpp (pure core), node, main.cpp}.
# Services arrive with their issues (follower, pipeline, logger).
