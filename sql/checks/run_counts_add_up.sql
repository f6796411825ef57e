-- A run's recordings are either ok or failed, and the latest run counts the recordings table.
with latest as (
    select * from runs order by started_at desc limit 1
), counted as (
    select count(*) as n, count(*) filter (where status = 'ok') as n_ok from recordings
)
select l.run_id, l.n_recordings, l.n_ok, l.n_failed, c.n as recordings_rows, c.n_ok as recordings_ok
from latest l, counted c
where l.n_ok + l.n_failed <> l.n_recordings or l.n_recordings <> c.n or l.n_ok <> c.n_ok
