-- Each detected step assigned to the segment that holds its midpoint (start_s <= mid < end_s):
-- the segment where most of the step happens, whatever point of the gait cycle the detector's
-- step start corresponds to. Times are on the recording's own clock, in s. The steps are those
-- of pdr_steps: in a recording without labels, the steps in walking intervals (4.4).
with steps_in as (
    select * from pdr_steps
),
segs as (
    select recording_id, segment_id, start_s, end_s, label, walked_distance_m, true_steps
    from segments
    where start_s is not null and end_s is not null
),
final as (
    select
        s.recording_id,
        g.segment_id,
        s.step_index,
        s.t_start_s,
        s.t_end_s,
        s.p1, s.p2, s.p3, s.p4, s.p5, s.p6
    from steps_in s
    join segs g
      on g.recording_id = s.recording_id
     and (s.t_start_s + s.t_end_s) / 2 >= g.start_s
     and (s.t_start_s + s.t_end_s) / 2 < g.end_s
)
select * from final
