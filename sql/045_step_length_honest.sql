-- Selection-honest distance of every walk of known length (nested leave-one-walk-out).
-- For a calibration walk h: the models are ranked without h (each other walk i of h's model group
-- predicted with K fitted on the walks other than h and i, eq. 14–16), the $model_average best are
-- kept, their K is fitted on the walks other than h (eq. 14) and h is predicted (eq. 15, the mean of
-- the kept models' estimates). Nothing that predicts h has seen h: this is the error to expect on a
-- new walk of the group, unlike step_length_models.rel_error_loo of the best model, whose choice saw
-- every walk. A walk left out of calibration (dropped packets) is predicted by the group's selected
-- models (step_length_models.selected), which never saw it.
-- Model group (where the models are ranked): the walk's calibration group when that group has at
-- least $min_group_walks calibration walks, else '(pooled)' (every group's calibration walks).
-- K group (whose walks fit K, eq. 14): the walk's own group whenever it has a calibration walk
-- other than the one predicted, else '(pooled)': a small group borrows the choice of model, not
-- its K (the subjects' K differ by more than a few walks' scatter).
-- model_scope 'shared': the inner ranking of a group's walk also counts the other groups'
-- leave-one-out errors (one model form for all groups, K per group). Distances m, errors fractions.
-- A walk with no detected step (step_length_walks.reason) stays, with a NULL estimate and that reason.
with w as (
    select * from step_length_walks
),
cal as (
    select * from w where calibration
),
gsize as (
    select calibration_group, count(distinct (recording_id, segment_id)) as n_cal
    from cal group by calibration_group
),
walk_groups as (
    select distinct w.calibration_group, w.recording_id, w.segment_id, w.walked_distance_m, w.calibration,
           w.n_steps = 0 as no_steps, coalesce(g.n_cal, 0) as n_group_walks,
           case when coalesce(g.n_cal, 0) >= $min_group_walks then w.calibration_group else '(pooled)' end as model_group,
           case when coalesce(g.n_cal, 0) - case when w.calibration then 1 else 0 end >= 1 then w.calibration_group
                else '(pooled)' end as k_group
    from w left join gsize g using (calibration_group)
),
tot as (
    select calibration_group as grp, pattern, q, sum(walked_distance_m) as s, sum(sum_pq) as p, count(*) as n
    from cal group by calibration_group, pattern, q
    union all
    select '(pooled)', pattern, q, sum(walked_distance_m), sum(sum_pq), count(*)
    from cal group by pattern, q
),
group_loo as (
    select c.calibration_group, c.pattern, c.q,
           sum(abs((t.s - c.walked_distance_m) / (t.p - c.sum_pq) * c.sum_pq - c.walked_distance_m)) as abs_err,
           sum(c.walked_distance_m) as s
    from cal c
    join tot t on t.grp = c.calibration_group and t.pattern = c.pattern and t.q = c.q
    where t.n > 1 and t.p - c.sum_pq > 0
    group by c.calibration_group, c.pattern, c.q
),
all_groups_loo as (
    select pattern, q, sum(abs_err) as abs_err, sum(s) as s from group_loo group by pattern, q
),
held_out as (
    select c.*, g.model_group, g.k_group
    from cal c join walk_groups g using (calibration_group, recording_id, segment_id)
),
pairs as (
    select h.recording_id, h.segment_id, h.calibration_group, h.model_group, h.pattern, h.q,
           i.walked_distance_m as s_i,
           (t.s - h.walked_distance_m - i.walked_distance_m)
               / nullif(t.p - h.sum_pq - i.sum_pq, 0) * i.sum_pq as pred_i            -- eq. 14 without h, i; eq. 15
    from held_out h
    join cal i on i.pattern = h.pattern and i.q = h.q
              and (h.model_group = '(pooled)' or i.calibration_group = h.calibration_group)
              and not (i.recording_id = h.recording_id and i.segment_id = h.segment_id)
    join tot t on t.grp = h.model_group and t.pattern = h.pattern and t.q = h.q
),
inner_errors as (
    select recording_id, segment_id, calibration_group, model_group, pattern, q,
           sum(abs(pred_i - s_i)) as abs_err, sum(s_i) as s, count(pred_i) = count(*) as complete
    from pairs
    group by recording_id, segment_id, calibration_group, model_group, pattern, q
),
criterion as (
    select e.recording_id, e.segment_id, e.model_group, e.pattern, e.q,
           case when e.model_group <> '(pooled)' and $model_scope = 'shared'
                then (e.abs_err + a.abs_err - coalesce(g.abs_err, 0)) / (e.s + a.s - coalesce(g.s, 0))
                else e.abs_err / e.s end as inner_rel_error                          -- eq. 16 on the walks other than h
    from inner_errors e
    left join all_groups_loo a using (pattern, q)
    left join group_loo g on g.calibration_group = e.calibration_group and g.pattern = e.pattern and g.q = e.q
    where e.complete and e.s > 0
),
inner_ranked as (
    select *, rank() over (partition by recording_id, segment_id
                           order by inner_rel_error asc, pattern, q desc) as inner_rank
    from criterion
),
nested as (
    select r.recording_id, r.segment_id,
           avg((t.s - h.walked_distance_m) / (t.p - h.sum_pq) * h.sum_pq) as estimated_m,  -- eq. 14 without h, eq. 15
           string_agg(r.pattern || '^' || round(r.q, 4)::varchar, ' ' order by r.inner_rank) as models
    from inner_ranked r
    join held_out h using (recording_id, segment_id, pattern, q)
    join tot t on t.grp = h.k_group and t.pattern = r.pattern and t.q = r.q
    where r.inner_rank <= $model_average and t.p - h.sum_pq > 0
    group by r.recording_id, r.segment_id
),
uncalibrated as (
    select x.recording_id, x.segment_id,
           avg(k.K * x.sum_pq) as estimated_m,                                     -- eq. 15
           string_agg(m.pattern || '^' || round(m.q, 4)::varchar, ' ' order by m.rank) as models
    from w x
    join walk_groups g using (calibration_group, recording_id, segment_id)
    join step_length_models m on m.calibration_group = g.model_group and m.pattern = x.pattern and m.q = x.q
    join step_length_models k on k.calibration_group = g.k_group and k.pattern = x.pattern and k.q = x.q
    where not x.calibration and m.selected and x.sum_pq is not null
    group by x.recording_id, x.segment_id
),
estimates as (
    select * from nested
    union all
    select * from uncalibrated
),
final as (
    select
        g.recording_id,
        g.segment_id,
        g.calibration_group,
        g.model_group,
        g.k_group,
        g.calibration,
        g.n_group_walks,
        g.walked_distance_m as true_m,
        e.estimated_m as estimated_m_selection_honest,
        e.estimated_m / g.walked_distance_m - 1 as rel_error_selection_honest,
        e.models,
        g.n_group_walks < 3 as few_walks,
        case when g.no_steps then 'no step detected in the walk'
             when e.estimated_m is null then 'too few calibration walks to choose a model without this walk'
             when g.model_group = '(pooled)'
             then 'group has ' || g.n_group_walks || ' calibration walk' || case when g.n_group_walks = 1 then '' else 's' end
                  || ', fewer than [step_length] min_group_walks = '
                  || $min_group_walks || ': models ranked over all groups, '
                  || case when g.k_group = '(pooled)' then 'K pooled over all groups too (no other walk of the group)'
                          else 'K fitted on the group''s own walks' end
        end as note
    from walk_groups g
    left join estimates e using (recording_id, segment_id)
    order by g.calibration_group, g.recording_id, g.segment_id
)
select * from final
