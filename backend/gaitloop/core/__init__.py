"""The method of Menner et al. (reward model, steady-state model, control law) as pure functions.

Nothing in this package performs I/O, touches a database or imports web code: it can be imported
in a notebook. Services wrap it. Modules (docs/method.md has the conventions):

settings, phases, signals   contracts: Table I settings, gait phases, recordings
features                    Recording → (4, 12) Table II features per leg
scaling                     z-score Scaler
reward, reward_conic        eq. (3, 5): RewardModel, fit_reward_model, RewardFitter; direct Clarabel
steady_state                eq. (7): SteadyStateModel, fit_steady_state (with intercept)
control, strategies         eq. (6) + selection: recommend, Recommendation, StepContext,
                            Recommender, choose_step, step_recommendation; paper / mean_reversion /
                            random strategies
dataset, model              Dataset (from_arrays, from_frame); Hyperparameters, TrainedModel,
                            train_model
hyperparameters, fitting    Hyperparameters; the reward fits shared by model, crossval and forward
forward/                    the shipped strategy: forward model, IPG estimate and posterior,
                            ForwardConfig, ForwardBundle, train_forward, ForwardRecommender
evaluation, crossval        Tables III–V, cross_validate
trials                      Table VII: TrialRecord, StepRecord, table7
runner                      the closed loop with any plant, rater and strategy: Plant, Rater,
                            run_loop, to_records (gaitloop.library gathers the public API)
synthetic                   a small synthetic study for tests, benchmarks and examples
"""
