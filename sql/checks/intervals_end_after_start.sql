-- Segments, motion intervals, static intervals and windows end after they start.
with bad as (
    select 'segments' as table_name, recording_id, start_s, end_s from segments where end_s <= start_s
    union all
    select 'motion_intervals', recording_id, start_s, end_s from motion_intervals where end_s <= start_s
    union all
    select 'static_intervals', recording_id, start_s, end_s from static_intervals where end_s <= start_s
    union all
    select 'window_features', recording_id, window_start_s, window_end_s from window_features
    where window_end_s <= window_start_s
)
select * from bad
