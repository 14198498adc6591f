# @package _global_
# Machine-local overrides (e.g. data.num_workers, paths.cache_dir); empty by default.
{}
