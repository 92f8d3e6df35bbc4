# @package _global_
# Vanilla policy gradient: E[log pi * A].
algo: vpg
