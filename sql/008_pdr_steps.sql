-- The steps that feed step counts, step-length models, distances and tracks (4.4: walking
-- enables PDR). mode_source says why a step is kept:
--   'labels'       the recording has labels (activity or labelled segments): every step is kept,
--                  the segments say what each stretch is;
--   'classifier'   no labels: only steps whose midpoint lies in a motion_intervals interval of a
--                  mode listed in [classify] pdr_modes;
--   'unclassified' no labels and no applied prediction (nothing labelled to train on): every
--                  step is kept, as without classification.
with recs as (
    select
        l.recording_id,
        l.has_labels,
        exists (select 1 from window_predictions p
                where p.recording_id = l.recording_id and p.scheme = 'applied' and p.model = $model)
            as classified
    from recording_labels l
),
pdr_intervals as (
    select recording_id, start_s, end_s
    from motion_intervals
    where list_contains($pdr_modes, label)
),
tagged as (
    select
        s.*,
        case when r.has_labels then 'labels' when r.classified then 'classifier' else 'unclassified' end
            as mode_source
    from steps s
    join recs r using (recording_id)
),
final as (
    select *
    from tagged t
    where t.mode_source <> 'classifier'
       or exists (select 1 from pdr_intervals i
                  where i.recording_id = t.recording_id
                    and (t.t_start_s + t.t_end_s) / 2 >= i.start_s
                    and (t.t_start_s + t.t_end_s) / 2 < i.end_s)
    order by recording_id, step_index
)
select * from final
