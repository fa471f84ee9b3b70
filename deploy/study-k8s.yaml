# The paper's study as a Kubernetes indexed Job: 16 pods, pod k runs shard k+1 of 16 into
# its own folder on a shared volume; merge afterwards with
#   driftfleet study merge --out /study/paper /study/shards/*
apiVersion: batch/v1
kind: Job
metadata:
  name: driftfleet-study
spec:
  completions: 16
  parallelism: 16
  completionMode: Indexed
  backoffLimit: 32          # a pod that fails resumes its shard where it stopped
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: study
          image: driftfleet:latest   # an image with the driftfleet binary on PATH
          command: ["sh", "-c"]
          args:
            - driftfleet study paper --shard "$((JOB_COMPLETION_INDEX + 1))/16" --jobs 2 --out "/study/shards/$JOB_COMPLETION_INDEX"
          resources:
            requests: { cpu: "2", memory: 4Gi }
          volumeMounts:
            - { name: study, mountPath: /study }
      volumes:
        - name: study
          persistentVolumeClaim: { claimName: driftfleet-study }
