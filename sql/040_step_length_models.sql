-- Step-length models Δs = K·p^q (eq. 13), one per calibration group, pattern and exponent, plus
-- the pseudo-group '(pooled)': every calibration walk of every group with one K.
-- K = Σ_i s_i / Σ_i Σ_k p_j(k_i)^q (eq. 14, generalised to walks of unequal length);
-- in-sample error ε = Σ_i |ŝ_i − s_i| / Σ_i s_i (eq. 16; equals the chapter's form for equal s_i);
-- leave-one-walk-out: walk i is predicted with K fitted on the other walks of its group.
-- Errors are fractions. Models are ranked by the leave-one-out error (ties: in-sample error).
-- Only calibration walks (step_length_walks.calibration) fit K and rank the models.
-- selected: the models the group's distances and tracks use ([step_length]): the $model_average
-- best by the group's own rank (model_scope 'group'; '(pooled)' always) or by shared_rank (model_scope
-- 'shared': the forms ranked by the leave-one-out error of every group with its own K, pooled).
-- A group with fewer than $min_group_walks calibration walks cannot rank 24 models on its own
-- walks: it selects the forms that '(pooled)' selects, with its own K (eq. 14 on its walks; the
-- subjects' K differ by more than a few walks' scatter: IPOL, a subject cut to 2 walks, 3.7 %
-- selection-honest with its own K, 6.0 % with the pooled K).
-- The best of 24 models on the same few walks flatters rel_error_loo: the selection-honest error
-- is in step_length_honest / step_length_groups.
with walks as (
    select calibration_group, recording_id, segment_id, pattern, q, walked_distance_m, sum_pq
    from step_length_walks where calibration
    union all
    select '(pooled)', recording_id, segment_id, pattern, q, walked_distance_m, sum_pq
    from step_length_walks where calibration
),
excluded as (
    select calibration_group, pattern, q, count(*) as n_walks_excluded
    from step_length_walks where not calibration
    group by calibration_group, pattern, q
    union all
    select '(pooled)', pattern, q, count(*)
    from step_length_walks where not calibration
    group by pattern, q
),
totals as (
    select calibration_group, pattern, q,
           sum(walked_distance_m) as total_m,
           sum(sum_pq) as total_pq,
           count(*) as n_walks
    from walks
    group by calibration_group, pattern, q
),
per_walk as (
    select
        w.calibration_group, w.pattern, w.q, w.walked_distance_m,
        t.total_m / t.total_pq * w.sum_pq as estimated_m,                       -- eq. 15
        case when t.n_walks > 1 and t.total_pq - w.sum_pq > 0
             then (t.total_m - w.walked_distance_m) / (t.total_pq - w.sum_pq) * w.sum_pq
        end as estimated_m_loo
    from walks w
    join totals t using (calibration_group, pattern, q)
),
errors as (
    select calibration_group, pattern, q,
           sum(abs(estimated_m - walked_distance_m)) / sum(walked_distance_m) as rel_error_in_sample,   -- eq. 16
           case when count(estimated_m_loo) = count(*)
                then sum(abs(estimated_m_loo - walked_distance_m)) / sum(walked_distance_m)
           end as rel_error_loo,
           avg(abs(estimated_m_loo - walked_distance_m) / walked_distance_m) as mean_rel_error_loo
    from per_walk
    group by calibration_group, pattern, q
),
shared as (
    select pattern, q,
           sum(abs(estimated_m_loo - walked_distance_m)) / sum(walked_distance_m) as rel_error_shared,
           rank() over (order by sum(abs(estimated_m_loo - walked_distance_m)) / sum(walked_distance_m) asc,
                        pattern, q desc) as shared_rank
    from per_walk
    where calibration_group <> '(pooled)' and estimated_m_loo is not null
    group by pattern, q
),
ranked as (
    select
        t.calibration_group,
        t.pattern,
        t.q,
        t.total_m / t.total_pq as K,                                            -- eq. 14
        e.rel_error_in_sample,
        e.rel_error_loo,
        e.mean_rel_error_loo,
        t.n_walks,
        coalesce(x.n_walks_excluded, 0) as n_walks_excluded,
        t.total_m,
        rank() over (partition by t.calibration_group
                     order by e.rel_error_loo asc nulls last, e.rel_error_in_sample asc, t.pattern, t.q desc) as rank,
        s.shared_rank
    from totals t
    join errors e using (calibration_group, pattern, q)
    left join excluded x using (calibration_group, pattern, q)
    left join shared s using (pattern, q)
),
pooled_selected as (
    select pattern, q, rank <= $model_average as pooled_selected
    from ranked
    where calibration_group = '(pooled)'
),
final as (
    select
        r.*,
        case when r.calibration_group <> '(pooled)' and r.n_walks < $min_group_walks then p.pooled_selected
             else case when r.calibration_group = '(pooled)' or $model_scope = 'group' then r.rank
                       else coalesce(r.shared_rank, r.rank) end <= $model_average
        end as selected,
        r.n_walks < 3 as few_walks
    from ranked r
    left join pooled_selected p using (pattern, q)
    order by r.calibration_group, r.rank
)
select * from final
