-- One row per calibration group: the model its distances and tracks use and its errors.
-- rel_error_selection_honest = Σ|ŝ_i − s_i| / Σ s_i over the group's calibration walks with the
-- nested leave-one-walk-out estimates of step_length_honest (eq. 16; the headline figure);
-- rel_error_loo_best: leave-one-walk-out error of the group's rank-1 model, whose choice saw every
-- walk (optimistic). Fractions. A group with fewer than 3 calibration walks is flagged (few_walks)
-- and warned about: its own errors are not measurable, whatever they read.
with honest as (
    select calibration_group,
           any_value(model_group) as model_group,
           count(*) filter (where calibration) as n_walks,
           count(*) filter (where not calibration) as n_walks_excluded,
           sum(abs(estimated_m_selection_honest - true_m)) filter (where calibration)
               / sum(true_m) filter (where calibration and estimated_m_selection_honest is not null)
               as rel_error_selection_honest,
           avg(abs(rel_error_selection_honest)) filter (where calibration) as mean_rel_error_selection_honest,
           max(abs(rel_error_selection_honest)) filter (where calibration) as max_rel_error_selection_honest,
           count(*) filter (where calibration and estimated_m_selection_honest is null) as n_walks_not_estimated
    from step_length_honest
    group by calibration_group
),
best as (
    select calibration_group, rel_error_loo as rel_error_loo_best, rel_error_in_sample as rel_error_in_sample_best
    from step_length_models where rank = 1
),
used as (
    select calibration_group as model_group,
           string_agg(pattern || '^' || round(q, 4)::varchar, ' ' order by rank) as models
    from step_length_models where selected
    group by calibration_group
),
final as (
    select
        h.calibration_group,
        h.model_group,
        u.models,
        h.n_walks,
        h.n_walks_excluded,
        h.rel_error_selection_honest,
        h.mean_rel_error_selection_honest,
        h.max_rel_error_selection_honest,
        b.rel_error_loo_best,
        b.rel_error_in_sample_best,
        h.n_walks_not_estimated,
        h.n_walks < 3 as few_walks,
        case when h.n_walks < 3
             then 'only ' || h.n_walks || ' calibration walk' || case when h.n_walks = 1 then '' else 's' end
                  || ' in group ' || h.calibration_group
                  || ': its step-length errors cannot be measured; add walks of known length'
                  || case when h.model_group = '(pooled)'
                          then ' (distances use the models ranked over all groups, with K fitted on this group''s walks)'
                          else '' end
        end as warning
    from honest h
    left join best b using (calibration_group)
    left join used u using (model_group)
    order by h.calibration_group
)
select * from final
