"""What people look at: the offline Altair HTML report of a run, and Rerun replays of episodes.

viz reads only the lake's catalog (the SQL relations of `queries/`, and the `steps` view for
replays); it computes no metric of its own.
"""
