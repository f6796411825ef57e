-- What the PDR track of every recording with a gyro is made of, step by step: the step length, the
-- heading and the start point. The track itself (eq. 19: x_k = x_{k-1} + Δs_k cos ψ̄_k,
-- y_k = y_{k-1} + Δs_k sin ψ̄_k, from x0_m, y0_m) is the stage `trajectory`, which runs
-- pipeline.signal.heading.propagate, the kernel the simulations (Tables 3-4) run too.
-- Δs_k = K·p^q (eq. 13), the mean over the selected
-- models (step_length_models.selected) of the recording's calibration group (a group with fewer
-- than [step_length] min_group_walks calibration walks selects the forms of '(pooled)', with its own K),
-- or of '(pooled)' when its group has no calibration walk.
-- Only the steps of pdr_steps (walking, 4.4) move the track.
-- ψ̄_k (rad) is the step-averaged heading of eq. 18 (steps.heading_rad).
with recs as (
    select recording_id, coalesce(calibration_group, 'all') as calibration_group,
           coalesce(x0_m, 0) as x0_m, coalesce(y0_m, 0) as y0_m
    from recordings
    where status = 'ok'
),
groups as (
    select distinct calibration_group, n_walks from step_length_models where calibration_group <> '(pooled)'
),
model as (
    select r.recording_id, r.x0_m, r.y0_m, m.pattern, m.q, m.K
    from recs r
    left join groups g using (calibration_group)
    join step_length_models m
      on m.calibration_group = case when coalesce(g.n_walks, 0) >= 1 then r.calibration_group else '(pooled)' end
    where m.selected and m.K is not null
),
step_lengths as (
    select
        s.recording_id, s.step_index, any_value(s.t_end_s) as t_end_s, any_value(s.heading_rad) as heading_rad,
        any_value(m.x0_m) as x0_m, any_value(m.y0_m) as y0_m,
        case when count(*) = 1 then any_value(m.pattern)
             else string_agg(m.pattern || '^' || round(m.q, 4)::varchar, ' ' order by m.pattern, m.q desc) end as pattern,
        case when count(*) = 1 then any_value(m.q) end as q,
        avg(m.K * pow(case m.pattern when 'p1' then s.p1 when 'p2' then s.p2 when 'p3' then s.p3
                                     when 'p4' then s.p4 when 'p5' then s.p5 else s.p6 end, m.q)) as step_length_m  -- eq. 13
    from pdr_steps s
    join model m using (recording_id)
    where s.heading_rad is not null
    group by s.recording_id, s.step_index
),
final as (
    select
        recording_id,
        step_index,
        t_end_s as t_s,
        heading_rad,
        step_length_m,
        x0_m,
        y0_m,
        pattern as model_pattern,
        q as model_q
    from step_lengths
    order by recording_id, step_index
)
select * from final
